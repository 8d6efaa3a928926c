"""Safety rows of the QP: the constraint-row type and the collision velocity dampers (17)-(20)."""
