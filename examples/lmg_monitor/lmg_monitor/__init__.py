"""lmg_monitor: an example user stack of los_mpc_guidance (a cross-track error alarm)."""
