"""Scenario snippets shared by tests (TOML text)."""

#: an n = 2 proposed controller with Example 2's gains (docs/method.md §5), k = (0, K2)
PROPOSED_N2 = """[subsystems.controller]
type = "proposed"
D = 2.0
b = [2.0, 1.0]
alpha = [4.0, 1.5]
kappa = 0.01
delta = 1.0
rho = 50.0
sigma = 1e-5
"""
