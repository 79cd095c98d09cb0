"""Recording a Python function as an Exudyn symbolic user function (evaluated in C++).

Used by models/implicit_control.py (the controller's torque law) and
fem_soil/symbolic_contact.py (the contact law).  Exudyn records the expression tree by calling
the function once with symbolic arguments; the tree and the recorded arguments must live as
long as the system that uses them (keep the returned tuple).  Exudyn 1.13.6 aborts on symbolic
vectors of 8 or more entries, so the vectors here are short (3 entries).
"""
from __future__ import annotations

import exudyn as exu

esym = exu.symbolic


def record_user_function(mbs, function, item: int, user_function_name: str,
                         vectors, vector_type: str):
    """Record ``function(mbs, t, itemNumber, *vectors)`` for Exudyn item ``item``.

    ``vectors``: (argument name, length) of the function's vector arguments, in order;
    ``vector_type``: Exudyn's type name of those arguments and of the return value
    ('StdVector' or 'StdVector3D').  Returns (user function, recorded arguments and value).
    """
    was = esym.GetRecording()
    esym.SetRecording(True)
    try:
        args = dict(mbs=mbs, t=esym.Real("t", 0.0), itemNumber=esym.Real("itemNumber", 0))
        args.update({name: esym.Vector(name, [0.0] * size) for name, size in vectors})
        value = esym.Vector(function(**args))
    finally:
        esym.SetRecording(was)
    recorded = {"functionName": function.__name__, "argList": list(args.values()),
                "argTypeList": ["MainSystem", "Real", "Index"] + [vector_type] * len(vectors),
                "returnValue": value, "returnType": vector_type}
    user_function = esym.UserFunction()
    user_function.SetUserFunctionFromDict(mbs, recorded, user_function_name, item, "None")
    return user_function, (args, value)
