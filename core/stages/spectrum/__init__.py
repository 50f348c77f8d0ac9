"""Stage 4, the spectrum (paper §7–8): P1/P2 reference elements (elements), assembly on the
bundle (fem), factorizations, the two-level preconditioner (twolevel), the block Krylov–Schur
solver (blockeig, borth) and the lowest eigenpairs (spectrum)."""
