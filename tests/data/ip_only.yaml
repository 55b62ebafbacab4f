# A scenario that needs no synthesis (the Fliess-Join iPI alone): cheap to run, for reliability tests.
extends: default
name: ip-only
seed: 11
simulation:
  random:
    count: 4
    duration_s: 60
  controllers: [ip]
