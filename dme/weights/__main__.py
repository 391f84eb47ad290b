"""``python -m dme.weights``: print the path of the shipped default checkpoint (for shell scripts)."""

from dme.weights import default_checkpoint

print(default_checkpoint())
