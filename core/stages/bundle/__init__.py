"""Stages 2–3, the flat bundle (paper §6): the star forests (stars), the transition values
ψ(U_τ, U_σ) of a class (bundle), sections evaluated at points and their phase winding (sections)."""
