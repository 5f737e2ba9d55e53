"""The tiny problem many tests run on, as the text of a problem file.

An integrator with a lag, one uncertain gain and a |T| bound, so that a QFT design and its scoring
take about a second; its reference design is hand-made. A PID meets |T| <= 1.5 (and 1.6); no loop
whose |T| reaches 1 at DC meets 0.9 (an integrating loop: T(0) = 1, Horowitz, "Quantitative
Feedback Design Theory", 1993).
"""

PROBLEM = """
name = "tiny"
[loops.main]
plant = "K/(s*(s + 1))"
parameters = { K = [1, 2] }
qft = { stability = 1.5, controller = "pid" }
evaluate = { horizon = 20, samples = 5 }
[loops.main.reference.lead]
controller = "0.5*(s + 0.2)/(s + 2)"
"""
