"""The roughcharge Python client (``roughcharge.clients.python.roughcharge_client``)."""

from roughcharge.clients.python.roughcharge_client import (
    APIError,
    AsyncClient,
    BuildTimeoutError,
    Client,
    LocalTable,
    RoughChargeClientError,
    TableBuildError,
    TableInfo,
    TransportError,
)

__all__ = [
    "APIError",
    "AsyncClient",
    "BuildTimeoutError",
    "Client",
    "LocalTable",
    "RoughChargeClientError",
    "TableBuildError",
    "TableInfo",
    "TransportError",
]
