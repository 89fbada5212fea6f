"""A serial port that vanishes (USB cable pulled) gives LinkError, never a raw OS error."""
import os
import pty

import pytest

from ubot.firmware.link import Link, LinkError


def test_requests_on_a_vanished_port_raise_link_error():
    master, slave = pty.openpty()
    name = os.ttyname(slave)
    link = Link(name, timeout_s=0.05, retries=0)
    os.close(master)
    os.close(slave)
    with pytest.raises(LinkError):
        link.off()
    with pytest.raises(LinkError):
        link.send("OFF")
    link.close()  # best effort, no exception
