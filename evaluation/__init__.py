"""Closed-loop evaluation of the scorers on held-out logs (docs/method.md §6).

    metrics    (package) nuPlan's closed-loop score as pure functions of arrays
    planning   (package) proposals and the closed-loop simulator
    baselines  (package) ER (PDM-Closed's scorer) and NC (the neural critic)
    scorers    the candidate scorers compared: SLN, crisp, ER, NC
    stage      `flora evaluate`: scenarios × scorers × modes, ablations → metrics/eval.json
    report     `flora report`: reports/report.html and report.md

A docstring-only package face: import the modules themselves.
"""
