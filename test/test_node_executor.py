"""The node's executor on real rclpy: chosen callbacks in the spinning thread, the rest pooled."""

import threading

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_support import TIMEOUT_S, ros_context
from std_srvs.srv import Trigger

from randvib_ros.node.client import client_qos
from randvib_ros.node.executor import ServingExecutor

CALLS = 3


def test_inline_group_runs_in_the_spinning_thread_and_the_rest_on_the_pool():
    seen: dict[str, set] = {'inline': set(), 'pooled': set()}
    after = []

    def answer(name):
        def callback(request, response):
            seen[name].add(threading.get_ident())
            return Trigger.Response(success=True, message=name)
        return callback

    with ros_context() as context:
        server = Node('executor_server', context=context)
        inline = MutuallyExclusiveCallbackGroup()
        server.create_service(Trigger, 'executor_test/inline', answer('inline'),
                              callback_group=inline)
        server.create_service(Trigger, 'executor_test/pooled', answer('pooled'))
        executor = ServingExecutor([inline], 2, context=context,
                                   after_inline=lambda: after.append(threading.get_ident()))
        executor.add_node(server)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        client_node = Node('executor_client', context=context)
        client_executor = SingleThreadedExecutor(context=context)
        client_executor.add_node(client_node)
        try:
            for name in ('inline', 'pooled'):
                client = client_node.create_client(Trigger, f'executor_test/{name}',
                                                   qos_profile=client_qos())
                assert client.wait_for_service(timeout_sec=TIMEOUT_S)
                for _ in range(CALLS):
                    future = client.call_async(Trigger.Request())
                    client_executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
                    assert future.done() and future.result().message == name
        finally:
            executor.shutdown()
            spinner.join(TIMEOUT_S)
            client_executor.shutdown()
            client_node.destroy_node()
            server.destroy_node()
    assert seen['inline'] == {spinner.ident}
    assert seen['pooled'] and spinner.ident not in seen['pooled']
    assert after == [spinner.ident] * CALLS          # after each inline callback, no other


def test_spin_until_future_complete_serves_the_call_and_returns_on_its_answer():
    """The executor spins the server and its own client until the answer, in one thread."""
    with ros_context() as context:
        node = Node('executor_self_call', context=context)
        inline = MutuallyExclusiveCallbackGroup()
        node.create_service(Trigger, 'executor_test/self',
                            lambda request, response: Trigger.Response(success=True,
                                                                       message='inline'),
                            callback_group=inline)
        client = node.create_client(Trigger, 'executor_test/self', qos_profile=client_qos())
        executor = ServingExecutor([inline], 2, context=context)
        executor.add_node(node)
        try:
            assert client.wait_for_service(timeout_sec=TIMEOUT_S)
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=TIMEOUT_S)
            assert future.done() and future.result().message == 'inline'
            never = executor.create_future()            # nothing completes it
            executor.spin_until_future_complete(never, timeout_sec=0.2)
            assert not never.done()                     # it returned at the timeout
        finally:
            executor.shutdown()
            node.destroy_node()
