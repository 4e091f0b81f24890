"""Breaks the open-don't-create rule of docs/consumers.md on purpose: creates mti/imu0/raw with
the PyPI iceoryx2 package's default settings, prints "created", and holds the service until
its standard input closes. tests/tests/iceoryx2_python_contract.rs then shows that the driver
cannot open its own topic.

    python iox2_create_with_defaults.py PREFIX ROOT_PATH
"""

import sys

import iceoryx2 as iox2

from iox2_raw_reader import RawImuSample


def main() -> None:
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(sys.argv[1])
    config.global_cfg.root_path = iox2.Path.new(sys.argv[2])
    node = (iox2.NodeBuilder.new().config(config)
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc))
    service = (node.service_builder(iox2.ServiceName.new("mti/imu0/raw"))
               .publish_subscribe(RawImuSample).open_or_create())
    print("created", flush=True)
    sys.stdin.read()
    del service


if __name__ == "__main__":
    main()
