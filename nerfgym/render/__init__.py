"""Renderers. Each has ``render(c2w [N,4,4], camera) -> (rgb uint8 [N,H,W,3], depth float32 [N,H,W])``."""
