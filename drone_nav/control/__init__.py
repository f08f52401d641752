"""The low-level controller: pure cascade (:mod:`.cascade`), rotor model (:mod:`.rotor`), the native
``mjcb_control`` dispatcher (:mod:`.native`) and its interpreted reference (:mod:`.reference`)."""
