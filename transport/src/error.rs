//! One error type per operation, each keeping iceoryx2's own error value as its source, so a
//! caller can tell one cause from another by variant: [`InstanceError`] (the `[transport]`
//! section), [`NodeError`], [`OpenError`] (a topic's services; see
//! [`OpenError::is_incompatible_layout`]), [`PortError`] (publishers, subscribers, notifiers,
//! listeners, and [`PortError::Taken`]), [`SendError`], [`ReceiveError`]; [`TransportError`]
//! is any of them.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};
use thiserror::Error;

use crate::{MAX_PREFIX_LEN, MAX_ROOT_PATH_LEN, PublisherOwner};

/// Why the `[transport]` section does not make an iceoryx2 instance.
#[derive(Debug, Error)]
pub enum InstanceError {
    /// The prefix is not a valid file name.
    #[error(
        "transport.prefix `{0}` is not a valid file name prefix (1 to {MAX_PREFIX_LEN} bytes, no `/`)"
    )]
    Prefix(String),
    /// The root path is not a valid absolute path.
    #[error(
        "transport.root_path `{0}` is not a valid path (absolute, at most {MAX_ROOT_PATH_LEN} bytes)"
    )]
    RootPath(String),
    /// The root path is not a directory.
    #[error("transport.root_path `{0}`: not a directory")]
    RootPathNotDirectory(String),
    /// The root path could not be created, read or narrowed to its owner.
    #[error("transport.root_path `{path}`: {source}")]
    RootPathIo {
        /// The root path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Why a node could not be created.
#[derive(Debug, Error)]
pub enum NodeError {
    /// The name is not a valid iceoryx2 node name.
    #[error("node name `{name}`: {source}")]
    Name {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: SemanticStringError,
    },
    /// iceoryx2 refused to create the node.
    #[error("creating the iceoryx2 node `{name}`: {source}")]
    Create {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: NodeCreationFailure,
    },
}

/// Why a topic's services could not be opened (or created).
#[derive(Debug, Error)]
pub enum OpenError {
    /// The service name is not valid for iceoryx2.
    #[error("service name `{name}`: {source}")]
    ServiceName {
        /// The name.
        name: String,
        /// iceoryx2's error.
        source: ServiceNameError,
    },
    /// The publish-subscribe service could not be opened or created.
    #[error("opening the publish-subscribe service `{service}`: {source}")]
    PublishSubscribe {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("opening the event service `{service}`: {source}")]
    Event {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: EventOpenOrCreateError,
    },
}

impl OpenError {
    /// The service exists with another payload type or layout: a process built from other
    /// sources runs in the instance (rebuild every process).
    pub fn is_incompatible_layout(&self) -> bool {
        matches!(
            self,
            OpenError::PublishSubscribe {
                source: PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes
                ),
                ..
            }
        )
    }
}

/// Why a port (publisher, subscriber, notifier, listener) could not be created.
#[derive(Debug, Error)]
pub enum PortError {
    /// Another live process publishes the topic already (one publisher per topic).
    #[error("{service} is already published by {owner}: stop it first (one publisher per topic)")]
    Taken {
        /// The service.
        service: String,
        /// The process that publishes it.
        owner: PublisherOwner,
    },
    /// iceoryx2 refused the publisher.
    #[error("creating a publisher of `{service}`: {source}")]
    Publisher {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: PublisherCreateError,
    },
    /// iceoryx2 refused the notifier.
    #[error("creating a notifier of `{service}`: {source}")]
    Notifier {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: NotifierCreateError,
    },
    /// iceoryx2 refused the subscriber.
    #[error("creating a subscriber of `{service}`: {source}")]
    Subscriber {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: SubscriberCreateError,
    },
    /// iceoryx2 refused the listener.
    #[error("creating a listener of `{service}`: {source}")]
    Listener {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: ListenerCreateError,
    },
}

/// Why a sample could not be sent.
#[derive(Debug, Error)]
pub enum SendError {
    /// No shared-memory slot could be loaned.
    #[error("loaning a sample of `{service}`: {source}")]
    Loan {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::LoanError,
    },
    /// The sample could not be delivered.
    #[error("sending a sample of `{service}`: {source}")]
    Send {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::SendError,
    },
    /// The subscribers could not be notified.
    #[error("notifying the subscribers of `{service}`: {source}")]
    Notify {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: NotifierNotifyError,
    },
}

/// Why receiving, or waiting to receive, failed.
#[derive(Debug, Error)]
pub enum ReceiveError {
    /// A sample could not be received.
    #[error("receiving from `{service}`: {source}")]
    Receive {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: iceoryx2::port::ReceiveError,
    },
    /// Waiting on (or reading) a service's events failed.
    #[error("waiting on the events of `{service}`: {source}")]
    Wait {
        /// The service.
        service: String,
        /// iceoryx2's error.
        source: ListenerWaitError,
    },
    /// A WaitSet could not be created.
    #[error("creating an iceoryx2 waitset: {0}")]
    WaitSetCreate(#[source] WaitSetCreateError),
    /// A listener or interval could not be attached to a WaitSet.
    #[error("attaching to an iceoryx2 waitset: {0}")]
    WaitSetAttach(#[source] WaitSetAttachmentError),
    /// Waiting on a WaitSet failed.
    #[error("waiting on an iceoryx2 waitset: {0}")]
    WaitSetRun(#[source] WaitSetRunError),
}

/// Any failure of the transport: one of the per-operation errors.
#[derive(Debug, Error)]
pub enum TransportError {
    /// The `[transport]` section.
    #[error(transparent)]
    Instance(#[from] InstanceError),
    /// Creating a node.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// Opening a topic's services.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Creating a port.
    #[error(transparent)]
    Port(#[from] PortError),
    /// Sending.
    #[error(transparent)]
    Send(#[from] SendError),
    /// Receiving or waiting.
    #[error(transparent)]
    Receive(#[from] ReceiveError),
}

impl TransportError {
    /// The service exists with another payload type or layout (see
    /// [`OpenError::is_incompatible_layout`]).
    pub fn is_incompatible_layout(&self) -> bool {
        matches!(self, TransportError::Open(e) if e.is_incompatible_layout())
    }

    /// Another live process publishes the topic ([`PortError::Taken`]).
    pub fn is_taken(&self) -> bool {
        matches!(self, TransportError::Port(PortError::Taken { .. }))
    }
}
