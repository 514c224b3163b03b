/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: HTTP access to the roughcharge service
\*---------------------------------------------------------------------------*/

#include "roughChargeClient.H"
#include "roughChargeWire.H"

#include "IFstream.H"
#include "IOstreams.H"
#include "error.H"

#include <curl/curl.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <sstream>
#include <thread>

namespace
{

bool littleEndianHost()
{
    const uint32_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
}

struct curlGlobal
{
    curlGlobal() { curl_global_init(CURL_GLOBAL_DEFAULT); }
    ~curlGlobal() { curl_global_cleanup(); }
};

} // End anonymous namespace


// * * * * * * * * * * * * * Private Member Functions * * * * * * * * * * * //

size_t Foam::roughCharge::Client::writeCallback
(
    char* ptr,
    size_t size,
    size_t n,
    void* user
)
{
    std::vector<char>& body = *static_cast<std::vector<char>*>(user);
    body.insert(body.end(), ptr, ptr + size*n);
    return size*n;
}


long Foam::roughCharge::Client::perform
(
    const std::string& method,
    const std::string& path,
    const void* data,
    size_t size,
    const char* contentType
)
{
    CURL* curl = static_cast<CURL*>(curl_);
    const std::string url = baseUrl_ + path;

    body_.clear();
    curl_easy_setopt(curl, CURLOPT_URL, url.c_str());

    curl_slist* headers = static_cast<curl_slist*>(headers_);
    if (headers)
    {
        curl_slist_free_all(headers);
        headers = nullptr;
    }
    headers = curl_slist_append(headers, "Expect:");
    headers = curl_slist_append(headers, "Accept: application/octet-stream, application/json");
    if (contentType)
    {
        headers = curl_slist_append
        (
            headers,
            (std::string("Content-Type: ") + contentType).c_str()
        );
    }
    headers_ = headers;
    curl_easy_setopt(curl, CURLOPT_HTTPHEADER, headers);

    if (method == "POST")
    {
        curl_easy_setopt(curl, CURLOPT_POST, 1L);
        curl_easy_setopt(curl, CURLOPT_POSTFIELDS, data);
        curl_easy_setopt
        (
            curl,
            CURLOPT_POSTFIELDSIZE_LARGE,
            static_cast<curl_off_t>(size)
        );
    }
    else
    {
        curl_easy_setopt(curl, CURLOPT_HTTPGET, 1L);
    }

    char errbuf[CURL_ERROR_SIZE];
    errbuf[0] = '\0';
    curl_easy_setopt(curl, CURLOPT_ERRORBUFFER, errbuf);

    const CURLcode rc = curl_easy_perform(curl);
    ++nRequests_;
    if (rc != CURLE_OK)
    {
        std::ostringstream msg;
        msg << "cannot reach the roughcharge service: " << method << " " << url
            << " failed: " << (errbuf[0] ? errbuf : curl_easy_strerror(rc))
            << ".\n    Is `roughcharge serve` running at " << baseUrl_
            << " (dictionary entry serviceUrl)? Or use `mode table;` with a"
            << " downloaded table.";
        throw std::runtime_error(msg.str());
    }
    long status = 0;
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &status);
    return status;
}


void Foam::roughCharge::Client::httpError
(
    const std::string& what,
    const std::string& path,
    long status
) const
{
    std::string msg(body_.begin(), body_.end());
    if (msg.size() > 2000)
    {
        msg = msg.substr(0, 2000) + "...";
    }
    std::ostringstream os;
    os  << what << " failed: " << baseUrl_ << path << " answered HTTP "
        << status << "\n    " << msg;
    throw std::runtime_error(os.str());
}


// * * * * * * * * * * * * * * * * Constructors  * * * * * * * * * * * * * * //

Foam::roughCharge::Client::Client
(
    const std::string& baseUrl,
    double timeoutSeconds
)
:
    baseUrl_(baseUrl),
    timeout_(timeoutSeconds),
    curl_(nullptr),
    headers_(nullptr),
    nRequests_(0)
{
    static curlGlobal global;

    if (!littleEndianHost())
    {
        FatalErrorInFunction
            << "roughCharge: the binary batch format is little-endian; "
            << "this host is not" << exit(FatalError);
    }
    while (!baseUrl_.empty() && baseUrl_.back() == '/')
    {
        baseUrl_.pop_back();
    }
    if (baseUrl_.compare(0, 7, "http://") != 0 && baseUrl_.compare(0, 8, "https://") != 0)
    {
        FatalErrorInFunction
            << "roughCharge: serviceUrl must start with http:// or https://, got '"
            << baseUrl_.c_str() << "'" << exit(FatalError);
    }
    if (!(timeout_ > 0))
    {
        FatalErrorInFunction
            << "roughCharge: timeout must be > 0 s, got " << timeout_
            << exit(FatalError);
    }

    CURL* curl = curl_easy_init();
    if (!curl)
    {
        FatalErrorInFunction
            << "roughCharge: curl_easy_init failed" << exit(FatalError);
    }
    curl_ = curl;
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, &Client::writeCallback);
    curl_easy_setopt(curl, CURLOPT_WRITEDATA, &body_);
    curl_easy_setopt(curl, CURLOPT_TIMEOUT_MS, static_cast<long>(1000*timeout_));
    curl_easy_setopt
    (
        curl,
        CURLOPT_CONNECTTIMEOUT_MS,
        static_cast<long>(1000*timeout_)
    );
    curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(curl, CURLOPT_TCP_NODELAY, 1L);
    curl_easy_setopt(curl, CURLOPT_USERAGENT, "roughcharge-openfoam/1.0");
    // Never pick up a proxy from the environment for the service
    curl_easy_setopt(curl, CURLOPT_NOPROXY, "127.0.0.1,localhost,::1");
}


Foam::roughCharge::Client::~Client()
{
    if (headers_)
    {
        curl_slist_free_all(static_cast<curl_slist*>(headers_));
    }
    if (curl_)
    {
        curl_easy_cleanup(static_cast<CURL*>(curl_));
    }
}


// * * * * * * * * * * * * * * * Member Functions  * * * * * * * * * * * * * //

std::string Foam::roughCharge::Client::jsonString
(
    const std::string& json,
    const std::string& key
)
{
    const std::string quoted = "\"" + key + "\"";
    size_t pos = json.find(quoted);
    while (pos != std::string::npos)
    {
        size_t k = pos + quoted.size();
        while (k < json.size() && std::isspace(static_cast<unsigned char>(json[k])))
        {
            ++k;
        }
        if (k < json.size() && json[k] == ':')
        {
            ++k;
            while (k < json.size() && std::isspace(static_cast<unsigned char>(json[k])))
            {
                ++k;
            }
            if (k < json.size() && json[k] == '"')
            {
                const size_t end = json.find('"', k + 1);
                if (end != std::string::npos)
                {
                    return json.substr(k + 1, end - k - 1);
                }
            }
            return "";
        }
        pos = json.find(quoted, pos + 1);
    }
    return "";
}


void Foam::roughCharge::Client::checkHealth()
{
    const long status = perform("GET", "/health", nullptr, 0, nullptr);
    if (status != 200)
    {
        httpError("health check", "/health", status);
    }
}


std::string Foam::roughCharge::Client::tableStatus(const std::string& id)
{
    const std::string path = "/v1/tables/" + id;
    const long status = perform("GET", path, nullptr, 0, nullptr);
    if (status == 404)
    {
        throw std::runtime_error
        (
            "table '" + id + "' is missing on the service " + baseUrl_
          + " (HTTP 404).\n    Create it with POST /v1/tables (or give `table`"
            " a spec JSON file instead of an id)."
        );
    }
    if (status != 200 && status != 202)
    {
        httpError("table status", path, status);
    }
    const std::string json(body_.begin(), body_.end());
    const std::string state = jsonString(json, "status");
    if (state == "failed")
    {
        throw std::runtime_error
        (
            "the service failed to build table '" + id + "': " + json
        );
    }
    return state;
}


void Foam::roughCharge::Client::waitReady
(
    const std::string& id,
    double buildTimeout
)
{
    const auto start = std::chrono::steady_clock::now();
    double wait = 0.05;
    while (true)
    {
        const std::string state = tableStatus(id);
        if (state == "ready")
        {
            return;
        }
        const double elapsed = std::chrono::duration<double>
        (
            std::chrono::steady_clock::now() - start
        ).count();
        if (elapsed > buildTimeout)
        {
            std::ostringstream os;
            os  << "table '" << id << "' is still '" << state << "' after "
                << buildTimeout << " s (entry buildTimeout)";
            throw std::runtime_error(os.str());
        }
        std::this_thread::sleep_for(std::chrono::duration<double>(wait));
        wait = std::min(2*wait, 1.0);
    }
}


std::string Foam::roughCharge::Client::requestTable
(
    const fileName& specFile,
    double buildTimeout
)
{
    std::ifstream in(specFile.c_str(), std::ios::binary);
    if (!in)
    {
        throw std::runtime_error
        (
            "cannot read table spec file " + std::string(specFile)
        );
    }
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string spec = ss.str();

    const long status = perform
    (
        "POST", "/v1/tables", spec.data(), spec.size(), "application/json"
    );
    if (status != 200 && status != 202)
    {
        httpError("POST /v1/tables with spec " + specFile, "/v1/tables", status);
    }
    const std::string json(body_.begin(), body_.end());
    const std::string id = jsonString(json, "id");
    if (id.empty())
    {
        throw std::runtime_error
        (
            "POST /v1/tables answered without a table id: " + json
        );
    }
    if (jsonString(json, "status") != "ready")
    {
        waitReady(id, buildTimeout);
    }
    return id;
}


void Foam::roughCharge::Client::charge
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
)
{
    if (n <= 0)
    {
        return;
    }
    roughChargeWire::encodeRequest
    (
        mode, seed, static_cast<size_t>(n), u, r, q, request_
    );

    const std::string path = "/v1/tables/" + id + "/charge";
    const long status = perform
    (
        "POST", path, request_.data(), request_.size(),
        "application/octet-stream"
    );
    if (status != 200)
    {
        httpError("charge batch of " + std::to_string(n) + " impacts", path, status);
    }
    const std::string why = roughChargeWire::decodeResponse
    (
        body_.data(), body_.size(), static_cast<size_t>(n), dq, area, qAfter
    );
    if (!why.empty())
    {
        throw std::runtime_error(baseUrl_ + path + ": " + why);
    }
}


// ************************************************************************* //
