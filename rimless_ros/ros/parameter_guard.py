"""
Guard the parameter services of a node: a malformed request gets an answer, not an exception.

rclpy's :class:`rclpy.parameter_service.ParameterService` converts every
``rcl_interfaces/Parameter`` of a SetParameters / SetParametersAtomically
request with ``Parameter.from_parameter_msg``, which raises ``ValueError: 42 is
not a valid Parameter.Type`` for a type code outside ``rcl_interfaces/ParameterType``
(0..9; the field is a uint8, so any foreign client can send 10..255).  The
exception leaves the service callback, the executor never sends a response
(the client waits forever) and, without a guarded spin, the node dies.

:func:`guard_parameter_services` wraps the ``callback`` of the node's six
parameter services (rclpy's executor calls ``service.callback(request,
response)``; Jazzy and Kilted alike).  A SetParameters request: each parameter
with an unknown type code gets ``SetParametersResult(successful=False,
reason=...)`` (:func:`type_code_error`) and the valid ones are handed to rclpy
as before, each with its own result, in the request's order.  A
SetParametersAtomically request with an unknown type code anywhere is refused
as a whole; nothing changes.  Any other exception out of rclpy's callback (a
request no check here foresaw) is answered too: every parameter of a set
request unsuccessful with the exception's one-line text, an empty response for
a get/describe/list request; it is logged as one warning (throttled).
:func:`rimless_ros.ros.shutdown.node_main` calls it for every node it starts.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes,
                                ListParameters, SetParameters, SetParametersAtomically)
from rclpy.parameter import Parameter
from rimless_ros.output.reporting import one_line

PARAMETER_SERVICE_TYPES = (DescribeParameters, GetParameters, GetParameterTypes,
                           ListParameters, SetParameters, SetParametersAtomically)
"""The service types rclpy's ParameterService creates (``/<node>/<name>``)."""

WARNING_THROTTLE = 5.0
"""Seconds between two warnings about refused parameter requests on /rosout."""

Callback = Callable[[Any, Any], Any]


def valid_type_codes() -> str:
    """Return the valid ``ParameterValue.type`` codes as text: ``0 (not_set), 1 (bool), ...``."""
    return ', '.join(f'{t.value} ({t.name.lower()})' for t in Parameter.Type)


def type_code_error(parameter: Any) -> Optional[str]:
    """
    Return why the rcl_interfaces/Parameter ``parameter`` has an unknown type code, or None.

    One line naming the parameter, the code and the valid codes.
    """
    code = parameter.value.type
    if code in {t.value for t in Parameter.Type}:
        return None
    return (f'{parameter.name!r} has the unknown parameter type code {code}; valid codes: '
            f'{valid_type_codes()}')


def refused(reason: str) -> SetParametersResult:
    """Return an unsuccessful SetParametersResult with ``reason``."""
    return SetParametersResult(successful=False, reason=reason)


def guard_set_parameters(original: Callback) -> Callback:
    """Wrap rclpy's SetParameters callback: parameters with an unknown type are refused alone."""
    def callback(request: Any, response: Any) -> Any:
        reasons: Dict[int, str] = {}
        for i, p in enumerate(request.parameters):
            reason = type_code_error(p)
            if reason is not None:
                reasons[i] = reason
        if not reasons:
            return original(request, response)
        valid = [p for i, p in enumerate(request.parameters) if i not in reasons]
        results = iter(original(SetParameters.Request(parameters=valid),
                                SetParameters.Response()).results if valid else ())
        response.results = [refused(reasons[i]) if i in reasons else next(results)
                            for i in range(len(request.parameters))]
        return response
    return callback


def guard_set_parameters_atomically(original: Callback) -> Callback:
    """Wrap rclpy's SetParametersAtomically callback: an unknown type refuses the request."""
    def callback(request: Any, response: Any) -> Any:
        reasons = [r for r in map(type_code_error, request.parameters) if r is not None]
        if not reasons:
            return original(request, response)
        response.result = refused('; '.join(reasons) + '; nothing was changed')
        return response
    return callback


def failed_response(srv_type: Any, request: Any, reason: str) -> Any:
    """Return the answer to a request whose callback raised: unsuccessful, or empty."""
    response = srv_type.Response()
    if srv_type is SetParameters:
        response.results = [refused(reason) for _ in request.parameters]
    elif srv_type is SetParametersAtomically:
        response.result = refused(reason)
    return response


def answering(node: Any, service: Any, callback: Callback) -> Callback:
    """Return ``callback`` that answers (and logs) an exception instead of raising it."""
    def guarded(request: Any, response: Any) -> Any:
        try:
            return callback(request, response)
        except Exception as exc:  # noqa: B902 - any request a foreign client can form
            if not node.context.ok():
                raise  # the requested shutdown (see shutdown.node_main)
            reason = (f'malformed request refused by {service.service_name}: '
                      f'{type(exc).__name__}: {one_line(exc)}')
            node.get_logger().warning(reason, throttle_duration_sec=WARNING_THROTTLE)
            return failed_response(service.srv_type, request, reason)
    return guarded


def guard_parameter_services(node: Any) -> List[str]:
    """
    Guard the callbacks of ``node``'s own parameter services; return their names.

    Idempotent: a service already guarded is left as it is.
    """
    prefix = node.get_fully_qualified_name().rstrip('/') + '/'
    wrap = {SetParameters: guard_set_parameters,
            SetParametersAtomically: guard_set_parameters_atomically}
    names = []
    for service in node.services:
        if (service.srv_type not in PARAMETER_SERVICE_TYPES
                or not service.service_name.startswith(prefix)
                or getattr(service.callback, 'rimless_guarded', False)):
            continue
        inner = wrap.get(service.srv_type, lambda c: c)(service.callback)
        guarded = answering(node, service, inner)
        guarded.rimless_guarded = True  # type: ignore[attr-defined]
        service.callback = guarded
        names.append(service.service_name)
    return names
