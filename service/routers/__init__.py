"""The service's routes, one router per resource.

``health`` is served at the root; the others under the versioned prefix ``/v1``:
``robots`` (robots and their candidate libraries), ``identification`` (stacks of tasks),
``segmentation`` (sequences of stacks), ``mocap`` (BVH recordings and human actions),
``bags`` (ROS bag uploads),
``models`` (sequence models and their training jobs), ``stream`` (live segmentation).
"""
