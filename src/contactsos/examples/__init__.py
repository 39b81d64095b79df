"""Example systems of the paper (§V), built with the public constructor only."""
from .bean_bag import bean_bag
from .rimless_wheel import rimless_wheel

EXAMPLES = {"bean-bag": bean_bag, "rimless-wheel": rimless_wheel}

__all__ = ["bean_bag", "rimless_wheel", "EXAMPLES"]
