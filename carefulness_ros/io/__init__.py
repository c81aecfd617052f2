"""Bags, images, annotations and videos: the boundary between files/messages and numpy arrays."""
