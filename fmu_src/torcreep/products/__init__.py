"""The product catalogue (Tables 7 and 8) and its validation."""
