"""ROS 2 security with the PyPI wheels: what fails, and what the supported deployment relies on.

Findings pinned here (docs/security.md has the commands and the full error texts):

- The `ros-fastdds` wheel's libfastdds has no DDS-Security plugins (no builtin.PKI-DH,
  builtin.AES-GCM-GMAC or builtin.Access-Permissions), and the `ros-rmw-fastrtps-shared-cpp`
  wheel was built without security: it only carries the message that says so.
- With ROS_SECURITY_ENABLE=true and a valid SROS2-layout keystore (made here with openssl), a
  node cannot start: "This Fast DDS version doesn't have the security libraries". The node
  reports it on one line and exits 1.
- With ROS_SECURITY_STRATEGY=Permissive and no enclave, the node starts without any
  protection: a participant with no credentials calls the service and reads the topics. So
  nothing but the deployment (loopback discovery, a domain id of its own, OS isolation) keeps
  other participants out; a participant on another domain id does not see the node.
"""

import contextlib
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest
from randvib_interfaces.msg import ModelInfo
import rclpy
from rclpy.context import Context
from rclpy.signals import SignalHandlerOptions
from ros_support import ROOT, Client, Process, child_env, node_command

SECURITY_UNSUPPORTED = ("error creating node: This Fast DDS version doesn't have the security "
                        'libraries Please compile Fast DDS using the -DSECURITY=ON CMake option')
LIB = Path(sys.prefix) / 'lib'


def openssl(*args, cwd):
    subprocess.run(['openssl', *args], cwd=cwd, check=True, capture_output=True)


def make_keystore(root: Path, enclave: str) -> Path:
    """A keystore in SROS2's layout for one enclave, with openssl only (sros2 is not on PyPI)."""
    keystore = root / 'keystore'
    (keystore / 'public').mkdir(parents=True)
    (keystore / 'private').mkdir()
    directory = keystore / 'enclaves' / enclave.strip('/')
    directory.mkdir(parents=True)
    openssl('ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out',
            'private/ca.key.pem', cwd=keystore)
    openssl('req', '-new', '-x509', '-key', 'private/ca.key.pem', '-out', 'public/ca.cert.pem',
            '-days', '30', '-subj', '/CN=randvib_test_ca', cwd=keystore)
    openssl('ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out', 'key.pem',
            cwd=directory)
    openssl('req', '-new', '-key', 'key.pem', '-out', 'req.csr', '-subj',
            f'/CN={enclave.strip("/")}', cwd=directory)
    openssl('x509', '-req', '-in', 'req.csr', '-CA', str(keystore / 'public/ca.cert.pem'),
            '-CAkey', str(keystore / 'private/ca.key.pem'), '-CAcreateserial', '-out',
            'cert.pem', '-days', '30', cwd=directory)
    for name in ('identity_ca.cert.pem', 'permissions_ca.cert.pem'):
        shutil.copy(keystore / 'public/ca.cert.pem', directory / name)
    (directory / 'governance.xml').write_text(
        '<?xml version="1.0" encoding="UTF-8"?><dds><domain_access_rules><domain_rule>'
        '<domains><id_range><min>0</min><max>232</max></id_range></domains>'
        '<allow_unauthenticated_participants>false</allow_unauthenticated_participants>'
        '<enable_join_access_control>true</enable_join_access_control>'
        '<discovery_protection_kind>ENCRYPT</discovery_protection_kind>'
        '<liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>'
        '<rtps_protection_kind>SIGN</rtps_protection_kind><topic_access_rules><topic_rule>'
        '<topic_expression>*</topic_expression>'
        '<enable_discovery_protection>true</enable_discovery_protection>'
        '<enable_liveliness_protection>true</enable_liveliness_protection>'
        '<enable_read_access_control>true</enable_read_access_control>'
        '<enable_write_access_control>true</enable_write_access_control>'
        '<metadata_protection_kind>ENCRYPT</metadata_protection_kind>'
        '<data_protection_kind>ENCRYPT</data_protection_kind>'
        '</topic_rule></topic_access_rules></domain_rule></domain_access_rules></dds>')
    (directory / 'permissions.xml').write_text(
        f'<?xml version="1.0" encoding="UTF-8"?><dds><permissions><grant name="{enclave}">'
        f'<subject_name>CN={enclave.strip("/")}</subject_name><validity>'
        '<not_before>2020-01-01T00:00:00</not_before><not_after>2035-01-01T00:00:00'
        '</not_after></validity><allow_rule><domains><id_range><min>0</min><max>232</max>'
        '</id_range></domains><publish><topics><topic>*</topic></topics></publish>'
        '<subscribe><topics><topic>*</topic></topics></subscribe></allow_rule>'
        '<default>DENY</default></grant></permissions></dds>')
    for name in ('governance', 'permissions'):
        openssl('smime', '-sign', '-text', '-in', f'{name}.xml', '-out', f'{name}.p7s',
                '-signer', str(keystore / 'public/ca.cert.pem'), '-inkey',
                str(keystore / 'private/ca.key.pem'), cwd=directory)
    openssl('smime', '-verify', '-in', 'permissions.p7s', '-CAfile', 'permissions_ca.cert.pem',
            '-out', os.devnull, cwd=directory)
    return keystore


def test_wheels_carry_no_dds_security_plugins():
    fastdds = (LIB / 'libfastdds.so').read_bytes()
    for plugin in (b'builtin.PKI-DH', b'builtin.AES-GCM-GMAC', b'builtin.Access-Permissions',
                   b'dds.sec.auth.plugin'):
        assert plugin not in fastdds, plugin
    assert b'Received PID_IDENTITY_TOKEN but security is disabled' in fastdds
    rmw = (LIB / 'librmw_fastrtps_shared_cpp.so').read_bytes()
    assert b"This Fast DDS version doesn't have the security libraries" in rmw
    assert b'dds.sec.auth.builtin.PKI-DH.identity_ca' not in rmw


def security_env(keystore: Path, enclave: str, strategy: str) -> dict:
    return {**child_env(), 'ROS_SECURITY_ENABLE': 'true', 'ROS_SECURITY_STRATEGY': strategy,
            'ROS_SECURITY_KEYSTORE': str(keystore), 'ROS_SECURITY_ENCLAVE_OVERRIDE': enclave}


def test_enforced_security_cannot_start_the_node(tmp_path):
    keystore = make_keystore(tmp_path, '/randvib')
    runs = {}
    for enclave in ('/randvib', '/not_in_keystore'):
        runs[enclave] = subprocess.Popen(
            node_command('-r', f'__ns:=/secure{len(runs)}'), stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, cwd=ROOT, text=True,
            env=security_env(keystore, enclave, 'Enforce'))
    outcomes = {enclave: (popen.communicate(timeout=60), popen.returncode)
                for enclave, popen in runs.items()}
    (_, err), status = outcomes['/randvib']
    assert status == 1, err
    assert f'Found security directory: {keystore}/enclaves/randvib' in err
    assert err.strip().splitlines()[-1].startswith(f'randvib_node: error: {SECURITY_UNSUPPORTED}')
    (_, err), status = outcomes['/not_in_keystore']
    assert status == 1, err
    assert err.strip().splitlines()[-1] == (
        'randvib_node: error: failed to initialize rcl: SECURITY ERROR: directory '
        f"'{keystore}/enclaves/not_in_keystore' does not exist., at "
        '/project/src/rcl/security.c:202')


@contextlib.contextmanager
def context_on(domain_id: int):
    context = Context()
    rclpy.init(args=['test'], context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()


def test_permissive_node_is_open_to_any_participant_of_its_domain(tmp_path):
    keystore = make_keystore(tmp_path, '/some_other_enclave')
    env = security_env(keystore, '/randvib', 'Permissive')
    domain = int(env['ROS_DOMAIN_ID'])
    process = _start(env, tmp_path / 'node.log')
    try:
        with context_on(domain) as context:       # no ROS_SECURITY_* in this process
            client = Client(context, target='/permissive/randvib', name='no_credentials')
            try:
                client.wait_ready()
                response = client.call(node_id=8, direction='x', hard_mounted_frequency=144.4,
                                       mass_ratio=0.01)
                assert response.success
                info = client.latest(ModelInfo, '/permissive/randvib/model_info')
                assert info.source == 'builtin:paper_truss'
            finally:
                client.close()
        with context_on((domain + 50) % 101 + 1) as context:
            outsider = Client(context, target='/permissive/randvib', name='other_domain')
            try:
                assert not outsider.evaluate.wait_for_service(timeout_sec=2.0)
            finally:
                outsider.close()
    finally:
        status = process.stop()
    assert status == 0, process.output()[-2000:]


def _start(env: dict, log: Path) -> Process:
    """A node process with `env` (`Process` itself always starts with child_env())."""
    process = Process.__new__(Process)
    process.log_path = log
    process._log = open(log, 'w')
    process.popen = subprocess.Popen(node_command('-r', '__ns:=/permissive'),
                                     stdout=process._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=env, cwd=ROOT)
    return process


@pytest.fixture(autouse=True)
def _no_security_in_this_process():
    assert not any(k.startswith('ROS_SECURITY') for k in os.environ)
