"""Structure: modification of the generalized matrices in a fixed modal basis (Eq. 24-26)."""
