"""Scripts a user would copy, and the shipped sweep files (installed as ``grindfmu.examples``)."""
