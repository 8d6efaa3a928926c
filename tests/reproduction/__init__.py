"""The reproduction of the paper's Sec. V claims (issue 13, item 4): `python -m
tests.reproduction.claims` runs the four planners under the project's assumptions and under each
assumption that could flip a verdict, and writes the verdict table to RESULTS.md."""
