"""The paper's four stages: identify, complement, compose, adapt (pure numpy/scipy)."""
