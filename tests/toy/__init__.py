"""A toy category the add-a-category test registers, as docs/tutorial-add-a-category.md shows."""
