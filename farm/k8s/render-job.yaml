# Renders a snowfall shot as a Kubernetes Indexed Job: pod I of N renders the frames
# at positions I, I+N, I+2N, ... of the shot (`--shard auto` reads the pod's
# JOB_COMPLETION_INDEX, and N from SNOWFALL_SHARDS, which must equal `completions`),
# with --resume, so that a pod that is restarted (node drained, evicted, OOM-killed)
# keeps the frames it finished and renders the rest. Every pod writes into one
# ReadWriteMany volume (NFS, CephFS, EFS, Filestore, Azure Files: any storage class
# with an atomic rename and O_EXCL create).
#
#   docker build -f farm/Dockerfile -t REGISTRY/snowfall:latest . && docker push REGISTRY/snowfall:latest
#   # set `image:` below to REGISTRY/snowfall:latest, then:
#   kubectl apply -f farm/k8s/render-job.yaml
#   kubectl wait --for=condition=complete --timeout=1h job/snowfall-quickstart
#   kubectl run snowfall-status --rm -i --restart=Never --image=REGISTRY/snowfall:latest \
#     --overrides='{"spec":{"volumes":[{"name":"shot","persistentVolumeClaim":{"claimName":"snowfall-shot"}}],"containers":[{"name":"s","image":"REGISTRY/snowfall:latest","args":["status","/shot/quickstart"],"volumeMounts":[{"name":"shot","mountPath":"/shot"}]}]}}'
#
# More shards: change `completions`, `parallelism` and SNOWFALL_SHARDS together. A
# scene of your own: put it on the volume and name it instead of the image's
# /opt/snowfall/configs/quickstart.toml.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: snowfall-shot
spec:
  accessModes:
    - ReadWriteMany
  resources:
    requests:
      storage: 10Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: snowfall-quickstart
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 12
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: render
          image: snowfall:latest
          command: ["snowfall", "render", "/opt/snowfall/configs/quickstart.toml", "--out", "/shot/quickstart", "--shard", "auto", "--resume", "--threads", "1"]
          env:
            - name: SNOWFALL_SHARDS
              value: "4"
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          volumeMounts:
            - name: shot
              mountPath: /shot
      volumes:
        - name: shot
          persistentVolumeClaim:
            claimName: snowfall-shot
