"""``python -m pdpso.paper``: copy the reproduction's report and figures into docs/."""

from pdpso.paper.reproduce import publish

print(f"wrote {publish()}")
