from pdpso.__main__ import run

run()
