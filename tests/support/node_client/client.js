// An OPC UA client that is not asyncua (node-opcua), for tests/test_opcua.py: connect
// with a certificate and a user, browse the units, read PV and history-read it. Prints
// one JSON object; on a failure {"error": "<status code>"} and exit code 1.
// usage: node client.js ENDPOINT CERT KEY USER PASSWORD_FILE PKI_DIR CA_PEM CA_CRL_DER
// The site CA (and its revocation list) go into the client's PKI as trusted and as
// issuer, so the server's certificate, signed by it, verifies.
const fs = require("fs");
const {
  OPCUAClient, MessageSecurityMode, SecurityPolicy, UserTokenType,
  makeBrowsePath,
} = require("node-opcua-client");
const { OPCUACertificateManager } = require("node-opcua-certificate-manager");

const NAMESPACE = "urn:mlmpc:plant";

async function main() {
  const [endpoint, certificateFile, privateKeyFile, userName, passwordFile, pki, caPem, crl] =
    process.argv.slice(2);
  const clientCertificateManager = new OPCUACertificateManager({
    rootFolder: pki, automaticallyAcceptUnknownCertificate: false,
  });
  await clientCertificateManager.initialize();
  const caDer = Buffer.from(fs.readFileSync(caPem, "utf8")
    .replace(/-----[^-]+-----/g, "").replace(/\s+/g, ""), "base64");
  await clientCertificateManager.trustCertificate(caDer);
  await clientCertificateManager.addIssuer(caDer);
  await clientCertificateManager.addRevocationList(fs.readFileSync(crl), "issuers");
  await clientCertificateManager.addRevocationList(fs.readFileSync(crl), "trusted");
  const client = OPCUAClient.create({
    applicationName: "mlmpc-node-interop",
    applicationUri: "urn:mlmpc:client:node",
    securityMode: MessageSecurityMode.SignAndEncrypt,
    securityPolicy: SecurityPolicy.Basic256Sha256,
    certificateFile, privateKeyFile, clientCertificateManager,
    endpointMustExist: false,
    connectionStrategy: { maxRetry: 0, initialDelay: 100, maxDelay: 200 },
  });
  await client.connect(endpoint);
  try {
    const session = await client.createSession({
      type: UserTokenType.UserName, userName,
      password: fs.readFileSync(passwordFile, "utf8").trim(),
    });
    const ns = (await session.readNamespaceArray()).indexOf(NAMESPACE);
    const path = (p) => makeBrowsePath("ObjectsFolder", p);
    const site = await session.translateBrowsePath(path(`/${ns}:Site`));
    const browsed = await session.browse(site.targets[0].targetId);
    const units = browsed.references.map((r) => r.browseName.name);
    const pvPath = await session.translateBrowsePath(path(`/${ns}:Site/${ns}:Unit_01/${ns}:PV`));
    const pvId = pvPath.targets[0].targetId;
    const pv = await session.read({ nodeId: pvId });
    const end = new Date(Date.now() + 365 * 24 * 3600 * 1000);
    const history = await session.readHistoryValue(pvId, new Date(0), end);
    console.log(JSON.stringify({
      units,
      pv: Array.from(pv.value.value || []),
      pv_source_timestamp: pv.sourceTimestamp,
      history_status: history.statusCode.name,
      history: (history.historyData.dataValues || []).map((d) => ({
        t: d.sourceTimestamp, v: Array.from((d.value && d.value.value) || []) })),
    }));
    await session.close();
  } finally {
    await client.disconnect();
  }
}

main().catch((err) => {
  const code = (err && err.statusCode && err.statusCode.name) || String(err && err.message);
  console.log(JSON.stringify({ error: code }));
  process.exit(1);
});
