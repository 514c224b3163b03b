"""The roughcharge Python client (``clients.python.roughcharge_client``)."""

from clients.python.roughcharge_client import (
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
