"""Stage 1, topology (paper §5, §10.1): H_1 with torsion and the Z2 cohomology basis (homology,
reduction), loops on the dual complex and their holonomies (loops), classes named by the
domain's loops (naming)."""
