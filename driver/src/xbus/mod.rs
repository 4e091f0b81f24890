//! Xbus, the MTi serial protocol (see `docs/xbus.md`): framing, messages and MTData2, with no
//! I/O inside.
