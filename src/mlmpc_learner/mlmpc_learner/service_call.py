"""One service the live learner calls (the plant's start, the MPC's model update)."""
from __future__ import annotations


class ServiceCall:
    """A client and its last call. A call whose predecessor was never answered goes
    through a new client: a client whose first requests crossed discovery can stay deaf
    to the answers."""

    def __init__(self, node, srv_type, name: str):
        self.node, self.srv_type, self.name = node, srv_type, name
        self.client = node.create_client(srv_type, name)
        self.last = None  # the future of the last call

    def ready(self) -> bool:
        return self.client.service_is_ready()

    def call(self, request, done) -> None:
        """Send `request`; done(future) when it is answered."""
        if self.last is not None and not self.last.done():
            self.node.get_logger().warn(f'no answer on {self.name}: calling through a new '
                                        'client')
            self.node.destroy_client(self.client)
            self.client = self.node.create_client(self.srv_type, self.name)
        self.last = self.client.call_async(request)
        self.last.add_done_callback(done)
