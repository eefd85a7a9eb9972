"""The line scenario the benchmark scripts launch (5 m apart, heading 180°,
`d_min = 2`, `d_max = 20`, ω = 0.6, shortest arc), with what each script varies."""


def line_scenario(name, seed, followers, speed, perception, run, step_radius=1.25, sectors=16):
    """The TOML text: `perception` and `run` are the bodies of those tables (lines of
    `key = value`, each ending in a newline)."""
    return f"""name = "{name}"
seed = {seed}

[swarm]
followers = {followers}
altitude_m = 12.0
speed_mps = {speed}

[quantizer]
step_radius = {step_radius}
sectors = {sectors}
omega = 0.6
angle_update = "shortest-arc"

[safety]
d_min = 2.0
d_max = 20.0

[formation]
shape = "line"
spacing_m = 5.0
heading_deg = 180.0

[perception]
{perception}
[run]
{run}"""
