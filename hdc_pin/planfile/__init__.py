"""Plan files: the strict format (:mod:`.format`), what commands read back (:mod:`.read`),
the one document assembly (:mod:`.document`), a problem's plan (:mod:`.write`) and a plan
timed again under limits (:mod:`.retimed`).

Import the module you need: ``format`` and ``read`` sit below the independent
replay (:mod:`hdc_pin.verify`), ``document``, ``write`` and ``retimed`` above it.
"""

from .format import FORMAT, VERSION, Plan, build_plan, load_plan, parse_plan, write_plan_document

__all__ = ["FORMAT", "VERSION", "Plan", "build_plan", "load_plan", "parse_plan", "write_plan_document"]
