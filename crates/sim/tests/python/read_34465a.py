"""An independent VISA client (pyvisa with the pure-Python pyvisa-py backend) reads the
simulated 34465A at the resource given on the command line: *IDN?, the set-up a lab script
writes, readings as ASCII and as a REAL,64 binary block. Prints one JSON object."""

import json
import sys

import pyvisa


def main() -> None:
    resource, count = sys.argv[1], int(sys.argv[2])
    rm = pyvisa.ResourceManager("@py")
    meter = rm.open_resource(resource, read_termination="\n", write_termination="\n", timeout=5000)
    identity = meter.query("*IDN?").strip()
    meter.write("*CLS")
    meter.write("CONF:VOLT:DC 10")
    meter.write("VOLT:DC:NPLC 1")
    meter.write("TRIG:SOUR IMM")
    meter.write(f"SAMP:COUN {count}")
    meter.write("FORM:DATA ASC")
    ascii_readings = meter.query_ascii_values("READ?")
    meter.write("FORM:DATA REAL,64")
    meter.write("INIT")
    binary_readings = meter.query_binary_values(
        f"DATA:REM? {count},WAIT", datatype="d", is_big_endian=True
    )
    error = meter.query("SYST:ERR?").strip()
    meter.close()
    rm.close()
    print(json.dumps({
        "identity": identity,
        "ascii": ascii_readings,
        "binary": list(binary_readings),
        "error": error,
    }))


if __name__ == "__main__":
    main()
