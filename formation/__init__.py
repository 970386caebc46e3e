"""formation: the pure formation library (no IO) — paper eqs 15–44 and everything around them.

Modules: `config` (strict TOML → frozen dataclasses), `trajectory` (leader references),
`shapes` (follower slots), `kinematics` (relative kinematics, eqs 15–37), `sliding_mode`
(the follower law, eqs 38–44), `leader` (leader tracking law), `metrics` (run quality).
Import the submodules directly; this package imports nothing so it stays cheap and pure.
"""
