"""Reference implementations that the tests check the production (fast) paths against."""
