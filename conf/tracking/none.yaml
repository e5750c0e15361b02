# No tracking: nothing is written to any store.
backend: none
