"""Stand-in for helper A's shape registry (branch ``shape-units``); replaced at the merge."""
