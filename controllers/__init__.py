"""PID, AFC and AFCAIL controllers (batched, model-only)."""
