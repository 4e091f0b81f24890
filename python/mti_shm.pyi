"""Type stubs of mti_shm: consume mti-shm IMU topics from iceoryx2 shared memory."""

from typing import Dict, Iterator, Literal, Optional, Tuple

import numpy as np
import numpy.typing as npt

RAW_TYPE_NAME: str
FILTERED_TYPE_NAME: str

class MtiError(RuntimeError):
    """An mti-shm operation failed (transport, iceoryx2)."""

Triad = Tuple[float, float, float]
Hexad = Tuple[float, float, float, float, float, float]
PublisherState = Literal["unknown", "up", "down", "dead"]

class Stats:
    """A subscription's loss accounting."""

    received: int
    missed: int
    sessions: int
    backwards: int
    invalid: int

class RawSample:
    """One raw sample: ns stamps on CLOCK_MONOTONIC, m/s², rad/s, a.u., °C."""

    seq: int
    session: int
    packet_counter: int
    sample_time_fine: int
    stamp_ns: int
    recv_ns: int
    publish_ns: int
    present: int
    status_word: int
    acc: Triad
    gyr: Triad
    mag: Triad
    quat: Tuple[float, float, float, float]
    temperature: float
    missed_before: int
    new_session: bool
    invalid_before: int

class FilteredSample:
    """One filtered sample (the raw sample's stamps, filtered acc and gyr, α and R̂)."""

    seq: int
    session: int
    stamp_ns: int
    recv_ns: int
    raw_publish_ns: int
    publish_ns: int
    algorithm: int
    flags: int
    present: int
    status_word: int
    acc: Triad
    gyr: Triad
    mag: Triad
    temperature: float
    alpha: Hexad
    r_hat: Hexad
    noise_std: Hexad
    smoothing_tau_s: Hexad
    missed_before: int
    new_session: bool
    invalid_before: int

class RawSubscription:
    """A subscription to mti/<device>/raw; stays on the thread that created it."""

    service_name: str
    def recv(self, timeout: Optional[float] = None) -> Optional[RawSample]: ...
    def try_recv(self) -> Optional[RawSample]: ...
    def drain(self, max: Optional[int] = None) -> npt.NDArray[np.void]: ...
    def stats(self) -> Stats: ...
    def fileno(self) -> int: ...
    def publisher_state(self) -> PublisherState: ...
    @staticmethod
    def dtype() -> np.dtype: ...
    def __iter__(self) -> Iterator[RawSample]: ...
    def __next__(self) -> RawSample: ...

class FilteredSubscription:
    """A subscription to mti/<device>/filtered; stays on the thread that created it."""

    service_name: str
    def recv(self, timeout: Optional[float] = None) -> Optional[FilteredSample]: ...
    def try_recv(self) -> Optional[FilteredSample]: ...
    def drain(self, max: Optional[int] = None) -> npt.NDArray[np.void]: ...
    def stats(self) -> Stats: ...
    def fileno(self) -> int: ...
    def publisher_state(self) -> PublisherState: ...
    @staticmethod
    def dtype() -> np.dtype: ...
    def __iter__(self) -> Iterator[FilteredSample]: ...
    def __next__(self) -> FilteredSample: ...

class DeviceSubscription:
    """A subscription to mti/<device>/device, the driver's device information."""

    def latest(self) -> Optional[Dict[str, str]]: ...

class Client:
    """A client of one device's topics in one iceoryx2 instance."""

    device: str
    def __init__(
        self,
        device: str = "imu0",
        prefix: Optional[str] = None,
        root_path: Optional[str] = None,
        buffer_size: Optional[int] = None,
    ) -> None: ...
    def subscribe_raw(self) -> RawSubscription: ...
    def subscribe_filtered(self) -> FilteredSubscription: ...
    def subscribe_device(self) -> DeviceSubscription: ...
