"""One error tree for octonav.

Every error a user can cause subclasses :class:`OctonavError` *and* the builtin it resembles, so callers can
catch either (rasterio style: ``RasterioIOError(RasterioError, OSError)``). The CLI maps ``OctonavError`` to
exit status 2 (3 for :class:`NoRoute`); the API maps it to a 4xx response in one exception handler.
"""

from __future__ import annotations


class OctonavError(Exception):
    """Base class of every error octonav raises on purpose."""

    #: machine-readable code used by the API error body
    code = "octonav_error"


class InvalidPointCloud(OctonavError, ValueError):
    """The input is not a usable LAS/LAZ point cloud (format, header, data or extent)."""

    code = "invalid_point_cloud"


class InvalidTrajectory(InvalidPointCloud):
    """The trajectory file given beside the point cloud is not usable."""

    code = "invalid_trajectory"


class InvalidConfig(OctonavError, ValueError):
    """A pipeline or profile parameter is outside its documented limits."""

    code = "invalid_config"


class UnknownProfile(OctonavError, KeyError):
    """An actor profile name that is neither built in nor a readable custom profile file."""

    code = "unknown_profile"

    def __str__(self) -> str:  # KeyError quotes its message; users want the plain sentence
        return str(self.args[0]) if self.args else "unknown profile"


class NoRoute(OctonavError, LookupError):
    """No path exists for the actor between the requested points."""

    code = "no_route"


class OutsideBuilding(OctonavError, ValueError):
    """A query point lies outside the processed building or inside a wall."""

    code = "outside_building"


class NotFound(OctonavError, LookupError):
    """A building, job or output that does not exist (or is not visible to the caller)."""

    code = "not_found"


class DatabaseUnavailable(OctonavError, ConnectionError):
    """The PostgreSQL/PostGIS database could not be reached or set up."""

    code = "database_unavailable"


class Unauthorized(OctonavError, PermissionError):
    """A request without a valid API key."""

    code = "unauthorized"


class PayloadTooLarge(InvalidPointCloud):
    """An upload over the configured byte limit, or a point cloud over the point cap."""

    code = "payload_too_large"


class UnsupportedMediaType(InvalidPointCloud):
    """An upload whose content is not a LAS/LAZ file (its first bytes are not ``LASF``)."""

    code = "unsupported_media_type"


class Conflict(OctonavError, RuntimeError):
    """The request clashes with the current state (e.g. a building that is still being processed)."""

    code = "conflict"


class RouteTooCostly(OctonavError, TimeoutError):
    """A route query that ran past its time budget (the server is busy or the query is too complex)."""

    code = "route_time_budget"
