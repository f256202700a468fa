"""Ground-truth experts with noise injection (DART labels); see docs/usim_experts.md."""
