/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: HTTP access to the roughcharge service

Class
    Foam::roughCharge::Client

Description
    Minimal libcurl client of the roughcharge REST service (v1):

      - POST /v1/tables (a table spec JSON) and GET /v1/tables/{id}, polled
        until the table is "ready";
      - POST /v1/tables/{id}/charge with the binary batch format of
        docs/contracts.md, little-endian, structure of arrays:
          request  RCQ1: char magic[4]; uint32 n, mode, flags; uint64 seed;
                   double u[n], r[n], q[n]   (flags bit 0: q present)
          response RCR1: char magic[4]; uint32 n; uint64 reserved;
                   double dq[n], area[n], qAfter[n]

    One curl handle is kept for the whole run (HTTP keep-alive); the
    "Expect: 100-continue" handshake is switched off. Every failure (service
    unreachable, HTTP error, malformed answer) throws std::runtime_error with
    a message that names the URL and quotes the service's JSON error message;
    the function object turns it into a FatalError on the main thread (charge
    batches may run on a worker thread, where FatalError must not be raised).

SourceFiles
    roughChargeClient.C

\*---------------------------------------------------------------------------*/

#ifndef roughChargeClient_H
#define roughChargeClient_H

#include "fileName.H"
#include "string.H"
#include "word.H"

#include <cstdint>
#include <string>
#include <vector>

namespace Foam
{
namespace roughCharge
{

class Client
{
    std::string baseUrl_;
    double timeout_;
    void* curl_;
    void* headers_;
    std::vector<char> body_;
    std::vector<unsigned char> request_;
    long nRequests_;

    //- Perform one request; returns the HTTP status, the body in body_
    long perform
    (
        const std::string& method,
        const std::string& path,
        const void* data,
        size_t size,
        const char* contentType
    );

    //- Throw std::runtime_error for a non-2xx answer
    [[noreturn]] void httpError
    (
        const std::string& what,
        const std::string& path,
        long status
    ) const;

    static size_t writeCallback(char* ptr, size_t size, size_t n, void* user);

public:

    //- Construct for service base URL (e.g. http://127.0.0.1:8000) and a
    //  per-request timeout (s)
    Client(const std::string& baseUrl, double timeoutSeconds);

    ~Client();

    Client(const Client&) = delete;
    void operator=(const Client&) = delete;

    //- Number of HTTP requests made so far
    long nRequests() const { return nRequests_; }

    //- Check GET /health (throws if the service cannot be reached)
    void checkHealth();

    //- Status of table id ("ready", "building", ...); throws on 404/failed
    std::string tableStatus(const std::string& id);

    //- POST a spec JSON file to /v1/tables, wait until ready (at most
    //  buildTimeout s); returns the table id
    std::string requestTable(const fileName& specFile, double buildTimeout);

    //- Wait until table id is ready (at most buildTimeout s)
    void waitReady(const std::string& id, double buildTimeout);

    //- One RCQ1 batch -> RCR1 answer (dq, area, qAfter: n each)
    void charge
    (
        const std::string& id,
        uint32_t mode,
        uint64_t seed,
        long n,
        const double* u,
        const double* r,
        const double* q,
        double* dq,
        double* area,
        double* qAfter
    );

    //- Value of a top-level string member of a flat JSON object ("" if absent)
    static std::string jsonString(const std::string& json, const std::string& key);
};


} // End namespace roughCharge
} // End namespace Foam

#endif

// ************************************************************************* //
