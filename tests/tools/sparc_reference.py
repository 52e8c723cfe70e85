"""SPARC of speed profiles by the reference implementation, monalysa (the library of SPARC's first
author). Reads {"fs": Hz, "profiles": [[...], ...]} as JSON from the file named by the first argument
and prints the SPARC of each profile as a JSON list. Run by tests/it/lab_tools.rs."""

import json
import sys

import numpy as np
from monalysa.quality.smoothness import sparc

with open(sys.argv[1]) as f:
    data = json.load(f)
print(json.dumps([float(sparc(np.array(p), data["fs"])[0]) for p in data["profiles"]]))
