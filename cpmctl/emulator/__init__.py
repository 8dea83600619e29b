"""Software-in-the-loop emulator of the CPM: the TRUE plant and its firmware's twin.

* :mod:`~cpmctl.emulator.plant` - the true, uncertain plant, integrated one control period per call;
* :mod:`~cpmctl.emulator.firmware` - the device behaviour of ``firmware_protocol/SPEC.md``;
* :mod:`~cpmctl.emulator.device` - plant + firmware + sensors + fault injection, frames in and out;
* :mod:`~cpmctl.emulator.inprocess` - lock-step use inside Python (tests, experiments);
* :mod:`~cpmctl.emulator.server` - serving over a pty (serial, slcan) or a python-can virtual bus.
"""
