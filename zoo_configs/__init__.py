"""The rl_zoo3 configs of this folder ship in the wheel as the package ``sb3_iql.zoo_configs``."""
