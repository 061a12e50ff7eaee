"""``python -m hdc_pin.cli``: the ``hdc-pin`` command line."""

from . import main_entry

main_entry()
