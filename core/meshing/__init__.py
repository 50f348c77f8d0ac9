"""Meshing (stage 0): from surfaces, curves or recipes to validated tetrahedral domains."""

#: what a surface bounds: the solid inside it, or its complement in a box or a ball
DOMAINS = ("solid", "box", "ball")
