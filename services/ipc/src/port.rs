//! Ports of a process graph: a [`Graph`] is this process's iceoryx2 node in a domain; a
//! [`Publisher`] sends a value and wakes the other side; a [`Subscriber`] receives values
//! and can wait for them with a [`Waiter`].

use std::fmt::Debug;
use std::time::Duration;

use balance_types::config::{WaitConfig, WaitStrategy};
use balance_types::services;
use balance_types::Domain;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::signal;
use crate::time::now_nanos;

/// Longest single blocking wait, so that a termination request is seen promptly.
const MAX_BLOCK: Duration = Duration::from_millis(20);

/// An iceoryx2 failure, with what we were doing when it happened.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    #[error("{context}: {detail}")]
    Iceoryx { context: String, detail: String },
}

fn err(context: impl Into<String>) -> impl FnOnce(&dyn Debug) -> IpcError {
    let context = context.into();
    move |e| IpcError::Iceoryx {
        context,
        detail: format!("{e:?}"),
    }
}

/// See [`domain_config`].
const SERVICE_CREATION_TIMEOUT: Duration = Duration::from_secs(15);

/// The iceoryx2 configuration of a domain: its own file prefix, so that its shared memory,
/// sockets and node records never mix with another domain's.
pub fn domain_config(domain: &Domain) -> Result<iceoryx2::config::Config, IpcError> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(domain.file_prefix().as_bytes())
        .map_err(|e| err(format!("domain {domain} gives an invalid file prefix"))(&e))?;
    // How long opening a service waits while another process is still creating it. The
    // default second is too short when the graph starts on a loaded 2-core machine (seen with
    // `spin` waits: a plant failed with `HangsInCreation` after 1.2 s while sensor-noise,
    // descheduled, was half-way through creating `balance/command/ready`).
    config.global.creation_timeout = SERVICE_CREATION_TIMEOUT;
    Ok(config)
}

/// This process's membership in a domain's graph.
pub struct Graph {
    node: Node<ipc::Service>,
    domain: Domain,
}

impl Graph {
    /// Joins `domain` as a node named `role` (shown by `balance status` and node listings).
    pub fn join(domain: &Domain, role: &str) -> Result<Self, IpcError> {
        let config = domain_config(domain)?;
        let name = NodeName::new(role).map_err(|e| err(format!("node name {role:?}"))(&e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("cannot join domain {domain}"))(&e))?;
        crate::clean::restrict_global_segments(domain);
        Ok(Self {
            node,
            domain: domain.clone(),
        })
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    fn data_service<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        IpcError,
    > {
        let service_name =
            ServiceName::new(name).map_err(|e| err(format!("service name {name:?}"))(&e))?;
        self.node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .max_publishers(services::MAX_CONTROLLERS + 2)
            .max_subscribers(services::MAX_SUBSCRIBERS)
            .max_nodes(services::MAX_SUBSCRIBERS + services::MAX_CONTROLLERS)
            .subscriber_max_buffer_size(services::SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(4)
            .history_size(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| {
                err(format!(
                    "cannot open service {name:?} in domain {}",
                    self.domain
                ))(&e)
            })
    }

    fn event_service(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let service_name =
            ServiceName::new(name).map_err(|e| err(format!("service name {name:?}"))(&e))?;
        self.node
            .service_builder(&service_name)
            .event()
            .max_notifiers(services::MAX_SUBSCRIBERS + services::MAX_CONTROLLERS)
            .max_listeners(services::MAX_SUBSCRIBERS)
            .max_nodes(services::MAX_SUBSCRIBERS + services::MAX_CONTROLLERS)
            .open_or_create()
            .map_err(|e| {
                err(format!(
                    "cannot open event service {name:?} in domain {}",
                    self.domain
                ))(&e)
            })
    }

    /// A publisher on data service `name` that wakes listeners of event service `ready`.
    pub fn publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
        ready: &str,
    ) -> Result<Publisher<T>, IpcError> {
        let publisher = self
            .data_service::<T>(name)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| err(format!("cannot publish on {name:?}"))(&e))?;
        let notifier = self
            .event_service(ready)?
            .notifier_builder()
            .create()
            .map_err(|e| err(format!("cannot notify on {ready:?}"))(&e))?;
        Ok(Publisher {
            publisher,
            notifier,
        })
    }

    /// A subscriber on data service `name`; `ready` is the event service its publisher
    /// notifies, used to block when waiting. Without `ready` the subscriber only polls.
    pub fn subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
        ready: Option<&str>,
    ) -> Result<Subscriber<T>, IpcError> {
        let subscriber = self
            .data_service::<T>(name)?
            .subscriber_builder()
            .buffer_size(services::SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| err(format!("cannot subscribe to {name:?}"))(&e))?;
        let listener = match ready {
            Some(ready) => Some(
                self.event_service(ready)?
                    .listener_builder()
                    .create()
                    .map_err(|e| err(format!("cannot listen on {ready:?}"))(&e))?,
            ),
            None => None,
        };
        Ok(Subscriber {
            subscriber,
            listener,
        })
    }
}

impl Graph {
    /// A subscriber on data service `name` that keeps only the newest sample (a buffer of
    /// one, which the publisher overwrites: the service has safe overflow), for a process
    /// that only needs to know how far a stream has got when it looks — the plant watching
    /// the measurements — without draining a backlog first. It only polls.
    pub fn watcher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
    ) -> Result<Subscriber<T>, IpcError> {
        let subscriber = self
            .data_service::<T>(name)?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| err(format!("cannot watch {name:?}"))(&e))?;
        Ok(Subscriber {
            subscriber,
            listener: None,
        })
    }
}

/// Sends values of `T` and wakes whoever waits for them.
pub struct Publisher<T: Debug + ZeroCopySend + Copy + 'static> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Publisher<T> {
    /// Publishes `value` (copied into a loaned shared-memory sample) and notifies.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        self.send_unannounced(value)?;
        self.notifier
            .notify()
            .map_err(|e| err("cannot notify")(&e))?;
        Ok(())
    }

    /// Publishes `value` without waking anyone: for a sample no receiver waits for, which
    /// the receiver finds when it next polls (a shadow controller's command in realtime).
    pub fn send_unannounced(&self, value: T) -> Result<(), IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err("cannot loan a sample")(&e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err("cannot send a sample")(&e))?;
        Ok(())
    }
}

/// Receives values of `T`.
pub struct Subscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: Option<Listener<ipc::Service>>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Subscriber<T> {
    /// The next value, if one is waiting (copied out of shared memory).
    #[inline]
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(err("cannot receive")(&e)),
        }
    }

    /// Discards pending wake-ups; see [`Waiter::wait`] for why this comes before a poll. A
    /// receiver that polls instead of waiting calls it before each poll, so that the
    /// wake-ups it ignores do not pile up.
    pub fn drain_wakeups(&self) {
        if let Some(listener) = &self.listener {
            let _ = listener.try_wait(|_| {});
        }
    }

    /// Blocks until a wake-up arrives or `timeout` passes.
    fn block(&self, timeout: Duration) {
        match &self.listener {
            Some(listener) => {
                let _ = listener.timed_wait(|_| {}, timeout);
            }
            None => std::thread::sleep(timeout.min(Duration::from_micros(200))),
        }
    }
}

/// Outcome of a wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake<R> {
    /// `poll` produced a value.
    Ready(R),
    /// The deadline passed first.
    Timeout,
    /// A termination request arrived.
    Stop,
}

/// Waits for input with one of the strategies DESIGN.md measured: `event` blocks at once,
/// `hybrid` polls with `yield_now` for up to `spin_us` and then blocks, `spin` never blocks.
#[derive(Debug, Clone, Copy)]
pub struct Waiter {
    strategy: WaitStrategy,
    spin_nanos: u64,
}

impl Waiter {
    pub fn new(config: WaitConfig) -> Self {
        Self {
            strategy: config.strategy,
            spin_nanos: config.spin_us as u64 * 1_000,
        }
    }

    /// Calls `poll` until it returns a value, the monotonic clock reaches `deadline_nanos`,
    /// or a termination request arrives. `sub` is the subscriber whose wake-ups end a block.
    ///
    /// Before every block the pending wake-ups are drained *and then* `poll` runs once more:
    /// a sample that arrived before the drain is found by that poll, one that arrives after it
    /// brings a fresh wake-up, so no sample waits for the timeout.
    pub fn wait<T, R>(
        &self,
        sub: &Subscriber<T>,
        deadline_nanos: u64,
        mut poll: impl FnMut() -> Option<R>,
    ) -> Wake<R>
    where
        T: Debug + ZeroCopySend + Copy + 'static,
    {
        let start = now_nanos();
        let spin_until = match self.strategy {
            WaitStrategy::Event => start,
            WaitStrategy::Hybrid => start.saturating_add(self.spin_nanos),
            WaitStrategy::Spin => u64::MAX,
        };
        loop {
            if let Some(r) = poll() {
                return Wake::Ready(r);
            }
            let now = now_nanos();
            if now >= deadline_nanos {
                return Wake::Timeout;
            }
            if signal::stop_requested() {
                return Wake::Stop;
            }
            if now < spin_until {
                std::thread::yield_now();
                continue;
            }
            sub.drain_wakeups();
            if let Some(r) = poll() {
                return Wake::Ready(r);
            }
            let left = Duration::from_nanos(deadline_nanos - now).min(MAX_BLOCK);
            sub.block(left);
        }
    }
}

impl Graph {
    fn request_response<Req, Resp>(
        &self,
        name: &str,
    ) -> Result<
        iceoryx2::service::port_factory::request_response::PortFactory<
            ipc::Service,
            Req,
            (),
            Resp,
            (),
        >,
        IpcError,
    >
    where
        Req: Debug + ZeroCopySend + Copy + Default + 'static,
        Resp: Debug + ZeroCopySend + Copy + Default + 'static,
    {
        let service_name =
            ServiceName::new(name).map_err(|e| err(format!("service name {name:?}"))(&e))?;
        self.node
            .service_builder(&service_name)
            .request_response::<Req, Resp>()
            .max_clients(services::MAX_SUBSCRIBERS)
            .max_servers(2)
            .max_nodes(services::MAX_SUBSCRIBERS + services::MAX_CONTROLLERS)
            .max_active_requests_per_client(2)
            .max_response_buffer_size(2)
            .open_or_create()
            .map_err(|e| {
                err(format!(
                    "cannot open control service {name:?} in domain {}",
                    self.domain
                ))(&e)
            })
    }

    /// The server side of a control service: answers requests when polled.
    pub fn server<Req, Resp>(&self, name: &str) -> Result<Server<Req, Resp>, IpcError>
    where
        Req: Debug + ZeroCopySend + Copy + Default + 'static,
        Resp: Debug + ZeroCopySend + Copy + Default + 'static,
    {
        let server = self
            .request_response::<Req, Resp>(name)?
            .server_builder()
            .create()
            .map_err(|e| {
                err(format!(
                    "cannot serve {name:?} (is another process already serving it?)"
                ))(&e)
            })?;
        Ok(Server { server })
    }

    /// The client side of a control service.
    pub fn client<Req, Resp>(&self, name: &str) -> Result<Client<Req, Resp>, IpcError>
    where
        Req: Debug + ZeroCopySend + Copy + Default + 'static,
        Resp: Debug + ZeroCopySend + Copy + Default + 'static,
    {
        let client = self
            .request_response::<Req, Resp>(name)?
            .client_builder()
            .create()
            .map_err(|e| err(format!("cannot call {name:?}"))(&e))?;
        Ok(Client {
            client,
            name: name.to_owned(),
        })
    }
}

/// Answers requests; polled by its owner's loop between ticks (no thread, no lock).
pub struct Server<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + 'static,
    Resp: Debug + ZeroCopySend + Copy + 'static,
{
    server: iceoryx2::port::server::Server<ipc::Service, Req, (), Resp, ()>,
}

impl<Req, Resp> Server<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + Default + 'static,
    Resp: Debug + ZeroCopySend + Copy + Default + 'static,
{
    /// Takes the next pending request, if any: the request and a handle to reply with.
    pub fn poll(&self) -> Result<Option<PendingRequest<Req, Resp>>, IpcError> {
        match self.server.receive() {
            Ok(Some(active)) => Ok(Some(PendingRequest {
                request: *active.payload(),
                active,
            })),
            Ok(None) => Ok(None),
            Err(e) => Err(err("cannot receive a request")(&e)),
        }
    }
}

/// A received request and the way back to its client.
pub struct PendingRequest<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + 'static,
    Resp: Debug + ZeroCopySend + Copy + 'static,
{
    pub request: Req,
    active: iceoryx2::active_request::ActiveRequest<ipc::Service, Req, (), Resp, ()>,
}

impl<Req, Resp> PendingRequest<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + Default + 'static,
    Resp: Debug + ZeroCopySend + Copy + Default + 'static,
{
    /// Sends the reply (the client may have gone; that is not an error of ours).
    pub fn reply(self, response: Resp) {
        let _ = self.active.send_copy(response);
    }
}

/// Sends requests and waits for their reply.
pub struct Client<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + 'static,
    Resp: Debug + ZeroCopySend + Copy + 'static,
{
    client: iceoryx2::port::client::Client<ipc::Service, Req, (), Resp, ()>,
    name: String,
}

/// Why a request got no answer.
#[derive(Debug, thiserror::Error)]
pub enum CallError {
    #[error("nobody serves {service:?} in domain {domain}; is the graph running? (`balance doctor --domain {domain}` lists its processes)")]
    NoServer { service: String, domain: String },
    #[error("{service:?} did not answer within {timeout_ms} ms")]
    Timeout { service: String, timeout_ms: u64 },
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl<Req, Resp> Client<Req, Resp>
where
    Req: Debug + ZeroCopySend + Copy + Default + 'static,
    Resp: Debug + ZeroCopySend + Copy + Default + 'static,
{
    /// Sends `request` and waits up to `timeout` for the reply.
    pub fn call(
        &self,
        request: Req,
        domain: &Domain,
        timeout: Duration,
    ) -> Result<Resp, CallError> {
        let start = now_nanos();
        let limit = timeout.as_nanos() as u64;
        // A server that exists but is not yet connected to this new client shows up after
        // its next poll; retry the send until a connection exists or the time is up.
        let pending = loop {
            let pending = self
                .client
                .send_copy(request)
                .map_err(|e| err(format!("cannot send to {:?}", self.name))(&e))?;
            if pending.number_of_server_connections() > 0 {
                break pending;
            }
            if now_nanos() - start > limit.min(500_000_000) {
                return Err(CallError::NoServer {
                    service: self.name.clone(),
                    domain: domain.to_string(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        loop {
            match pending.receive() {
                Ok(Some(reply)) => return Ok(*reply.payload()),
                Ok(None) => {}
                Err(e) => {
                    return Err(err(format!("cannot receive from {:?}", self.name))(&e).into())
                }
            }
            if now_nanos() - start > limit {
                return Err(CallError::Timeout {
                    service: self.name.clone(),
                    timeout_ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}
