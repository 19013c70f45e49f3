"""Whether this machine can build the generated C IDAS driver (SUNDIALS's headers and a C compiler):
the tests of ``integrator: idas_c`` and of the driver skip, saying why, where it cannot."""

from __future__ import annotations

import os
import shutil
import subprocess


def sundials_missing() -> str | None:
    """None, or why the driver cannot be built here."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return "no C compiler"
    probe = subprocess.run([cc, "-E", "-x", "c", "-"], input="#include <idas/idas.h>\n", capture_output=True,
                           text=True)
    if probe.returncode:
        return "SUNDIALS IDAS headers not found (Debian/Ubuntu: apt-get install libsundials-dev)"
    return None
